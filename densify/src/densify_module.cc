// Placeholder translation unit so that dlf_densify links before its sources exist.
