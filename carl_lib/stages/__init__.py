"""The notebooks' stages: what a notebook (or the command line) reads of earlier notebooks' products and how it
sets up its run from them. This is the one layer that names notebooks and product paths (:mod:`carl_lib.products`);
the library below it takes files and values as arguments.
"""
