"""Superimposed MNIST (paper section 5.1): memorize two digits pixel by pixel, then emit their sum.

Modules: ``mnist_source`` (data sources, cache, splits), ``pairs`` (episode generation, upscaling,
pixel subsets), ``env`` (``SMNISTEnv``), ``metrics`` (MSE, PSNR, pair identification). Nothing is
imported here, so registering the ids loads no data.
"""
