"""linestyle training toolkit (PyTorch): synthetic data, networks, losses, training loop, evaluation."""
