// Placeholder translation unit so that dlf_calib links before its sources exist.
