"""Small helpers shared by every stage (no stage imports here)."""
