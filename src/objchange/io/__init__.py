"""Files in and out: atomic writes, JSON, manifests, the reference store, weights, safe paths."""
