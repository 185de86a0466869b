"""The vibration feature (docs/method.md §1): per-pixel IIR band-pass, trailing moving windows and
the fused streaming feature.

``contract`` holds the input checks, result types and warm-up rules that the Taichi kernels
(``core``, ``iir``, ``window``, ``feature``) and their NumPy/SciPy twins (``reference``) share; the
two sides import it and never each other.
"""
