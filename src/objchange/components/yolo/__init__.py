"""YOLO proposals: darknet networks (OpenCV DNN or our PyTorch port), ultralytics ONNX exports."""
