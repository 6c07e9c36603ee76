"""carl_lib: the library behind the CARL replication notebooks.

Subpackages by concern: ``sim`` (the ring, SUMO through libsumo, its NumPy twin, one fleet control step),
``controllers``, ``perturbation``, ``congestion`` (the classifier), ``models`` (the behavioural-cloning model),
``evaluation`` (methods, rollouts, the grid, metrics), ``reporting`` (Table II, claims, figures, the comparison and
the attribution), ``rl`` (settings, environments, training, policies, parity), ``authors`` (the original authors'
models), ``i24`` (the I-24 MOTION pipeline); ``config`` (profiles), ``products`` (where products live),
``artifacts``, ``parallel``, ``verify``, ``notebooks`` (the papermill runner).

Importing it pins the numeric platform first (:mod:`carl_lib.numeric_platform`): the same profile gives the
same bytes on any x86-64 CPU that runs AVX2.
"""

from carl_lib import numeric_platform

numeric_platform.pin()


def _check_checkout() -> None:
    """Warn when this Python's virtual environment sits in another checkout than the carl_lib it imported (a copied
    tree's venv, run from outside the copy, imports the original's through its editable install): every product
    would go to the original checkout."""
    import sys
    import warnings
    from pathlib import Path

    here = Path(__file__).resolve().parents[1]
    venv_home = Path(sys.prefix).resolve().parent
    if sys.prefix != sys.base_prefix and (venv_home / "carl_lib" / "__init__.py").is_file() and venv_home != here:
        warnings.warn(
            f"this Python's virtual environment belongs to the checkout {venv_home}, but carl_lib was imported from "
            f"{here}, where its products go: run it from inside {venv_home}, or give the copy its own environment "
            "(make setup there)",
            RuntimeWarning,
            stacklevel=2,
        )


_check_checkout()

__version__ = "0.1.0"
