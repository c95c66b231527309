"""Experiment studies of jaxkin: TOML config -> frozen dataclass -> results/<study>/.

Run ``python -m experiments list``, ``python -m experiments run NAME [--smoke] [--out DIR]`` and
``python -m experiments report``. Each study lives in a module ``experiments/<module>.py`` that
registers itself with :func:`experiments.runner.study`; the module is found from the study name
(``<study>.py`` or the part before the first underscore, e.g. ``spherical_balance`` ->
``spherical.py``) or from ``module = "..."`` in the study's config file.
"""
