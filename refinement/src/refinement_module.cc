// Placeholder translation unit so that dlf_refinement links before its sources exist.
