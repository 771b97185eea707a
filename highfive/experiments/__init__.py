"""Experiments: the checker comparison and its report."""
