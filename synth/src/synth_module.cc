// Placeholder translation unit so that dlf_synth links before its sources exist.
