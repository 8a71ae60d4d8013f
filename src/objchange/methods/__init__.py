"""Change-detection methods: the registry (:mod:`objchange.methods.registry`) and one module
per method (the paper's seven, and ours)."""
