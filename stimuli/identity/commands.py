"""``facsim identities list``: the shipped identities (name, sex, age in years, ethnic mix, description).

``--modifiers`` lists the face-shape modifiers an identity file may use instead.
"""

from __future__ import annotations

import argparse

from .identities import face_modifiers, identities

__all__ = ["register", "format_identities", "format_modifiers"]


def register(subparsers) -> None:
    """Add ``identities`` to the ``facsim`` sub-commands."""
    p = subparsers.add_parser("identities", help="the face identities (MakeHuman sex, age, build, ethnic mix)")
    s = p.add_subparsers(dest="identities_command", required=True)
    q = s.add_parser("list", help="identities with sex, age, ethnic mix and description")
    q.add_argument("--modifiers", action="store_true", help="list the face-shape modifiers instead")
    q.set_defaults(func=_cmd_list)


def format_identities() -> str:
    """The table of ``facsim identities list`` (one row per identity, ``base`` first).

    >>> print(format_identities().splitlines()[0])
    name          sex     age  muscle weight  mix (african/asian/caucasian)  description
    """
    lines = [f"{'name':<13} {'sex':<6} {'age':>4}  {'muscle':>6} {'weight':>6}  {'mix (african/asian/caucasian)':<29}"
             "  description"]
    for ident in identities().values():
        if ident.is_base:
            lines.append(f"{ident.name:<13} {'-':<6} {'-':>4}  {'-':>6} {'-':>6}  {'-':<29}  {ident.description}")
            continue
        p, mix = ident.parameters, ident.mix
        mix_text = "/".join(f"{mix[r]:.2f}" for r in ("african", "asian", "caucasian"))
        lines.append(f"{ident.name:<13} {ident.sex:<6} {ident.age_years:>4g}  {p['muscle']:>6.2f} {p['weight']:>6.2f}  "
                     f"{mix_text:<29}  {ident.description}")
    return "\n".join(lines)


def format_modifiers() -> str:
    """The face-shape modifiers (name, range, MakeHuman targets)."""
    lines = [f"{'modifier':<26} {'range':<6} targets"]
    for name, (pos, neg) in face_modifiers().items():
        lines.append(f"{name:<26} {'-1..1' if neg else '0..1':<6} {', '.join(neg + pos)}")
    return "\n".join(lines)


def _cmd_list(args: argparse.Namespace) -> int:
    print(format_modifiers() if args.modifiers else format_identities())
    return 0
