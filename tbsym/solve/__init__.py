"""Numeric layer, in subpackages from lowest to highest: ``io``, ``model``, ``excitation``,
``engine``, ``config``, ``methods``, ``post``, ``study``, ``paper``; a module imports its own layer
and lower ones only.

Never imports SymPy; evaluates only the generated CasADi functions of ``tbsym.generated``.
"""
