"""One clear error for an optional dependency that is not installed: the extra that installs it.

The ``train`` and ``baselines`` extras (``pip install "odg-env[train]"``) bring the modules that
:mod:`fa_maddpg` and :mod:`odg_baselines` import at the top of their modules. Without them an import
raises :class:`MissingExtraError`, a :class:`ModuleNotFoundError` whose one-line message names the
missing module, the extra and the ``pip`` command, with the original error suppressed (``from None``);
the command lines print it as one ``prog: error: ...`` line with exit status 2.
"""

from __future__ import annotations

from typing import NoReturn

#: The importable modules each extra installs, as the ``except`` blocks of optional imports check them
#: (scipy comes with rliable).
EXTRA_MODULES: dict[str, tuple[str, ...]] = {
    "train": ("torch", "tqdm", "matplotlib", "rliable", "scipy"),
    "baselines": ("stable_baselines3", "supersuit", "torch", "tqdm"),
}


class MissingExtraError(ModuleNotFoundError):
    """An optional module is not installed. ``name`` is the module, ``extra`` the extra that installs it."""

    def __init__(self, extra: str, name: str, needed_by: str) -> None:
        super().__init__(
            f'{needed_by} needs the {extra} extra ({name} is not installed): pip install "odg-env[{extra}]"',
            name=name,
        )
        self.extra = extra


def raise_missing_extra(err: ModuleNotFoundError, extra: str, needed_by: str) -> NoReturn:
    """Re-raise ``err`` as :class:`MissingExtraError` when the missing module is one the extra installs.

    Call it in the ``except ModuleNotFoundError`` block of an optional import. Any other missing module
    (a broken installation of a dependency, a typo) is re-raised as it is.
    """
    top = (err.name or "").partition(".")[0]
    if top in EXTRA_MODULES[extra]:
        raise MissingExtraError(extra, top, needed_by) from None
    raise err
