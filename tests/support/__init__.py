"""Helpers the tests share: tiny Tier I workers and sweep configs, synthetic results, the
published-results checker, TensorBoard event reading."""
