"""Language field of LEGS: image/text encoders, crop pyramid supervision, the hash-grid field and queries."""
