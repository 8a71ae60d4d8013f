"""BING objectness (Cheng et al., CVPR 2014): features, model files, detection, training."""
