"""Correlation surfaces (docs/method.md §2.1-2.2): zero-mean normalised cross-correlation and its
statistics.

``contract`` holds the input checks, :class:`~.contract.SurfaceStats` and the template handling
both ``TemplateMatcher`` twins share. The Taichi side: ``core`` (lanes, array types, work split),
``fft`` (mixed-radix transforms), ``denominators``, ``direct`` and ``spectral`` (the two numerator
paths), ``stats`` and ``matcher`` (``TemplateMatcher``, ``match_template``). Their NumPy/OpenCV
twins are in ``reference``. The two sides import ``contract`` and never each other.
"""
