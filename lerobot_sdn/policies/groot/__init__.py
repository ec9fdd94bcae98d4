"""GR00T N1.7 with SDN."""
