"""Reusable skills (behaviours with typed ports) and the pure algorithms they wrap."""
