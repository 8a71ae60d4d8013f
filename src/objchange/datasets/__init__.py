"""Loaders that write pair manifests from public change-detection data sets (one module each),
and the real-image benchmark generator (:mod:`objchange.datasets.synth`)."""

#: Data set names of ``objchange dataset NAME``, each a module of this package.
DATASETS: tuple[str, ...] = ("malaga", "vl-cmu-cd", "pcd", "cdnet", "folder")
