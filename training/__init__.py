"""Training our own marker enhancer: synthetic data, PyTorch models, ONNX export, model card.

Imports torch only in the modules that need it (models, train, export), so the data side runs
without it.
"""
