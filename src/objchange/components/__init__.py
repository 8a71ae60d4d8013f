"""Per-image components (LCF maps, YOLO and BING proposals, dense keypoints) and their cache."""
