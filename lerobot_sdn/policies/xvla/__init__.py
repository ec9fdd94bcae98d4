"""X-VLA with SDN."""
