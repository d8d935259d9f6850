"""Robot definitions (TOML) shipped with rodocp: the paper's 1–5 segment robots and examples."""
