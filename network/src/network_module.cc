// Placeholder translation unit so that dlf_network links before its sources exist.
