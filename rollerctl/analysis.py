"""Reachable-twist analysis: Table II derived from the model (``rollerctl analyze dof``).

For a configuration at a representative grasp, the object twists ν (of the centre, in G)
that its joints can produce without slip are those for which some joint rate θ̇ = E u in
the configuration's joint basis E satisfies ``J_h E u = Gᵀ ν``: the ν-part of the null
space of ``[J_h E, −Gᵀ]``. An axis e_k is ``pure`` when e_k itself lies in that subspace,
``coupled`` when some reachable twist has a component along e_k but e_k alone is not
reachable, ``none`` otherwise. Couplings name the other axes the least-norm reachable
twist with a unit e_k component carries.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass

import numpy as np

from rollerctl.arguments import Parser, output_dir, positive_float
from rollerctl.configurations import (
    MODES,
    PAPER_TABLE_II,
    Configuration,
    Grasp,
    configuration,
    nominal_grasp,
    nominal_grasp_with,
)
from rollerctl.contact import Sphere, contacts, pose_from_position
from rollerctl.control.roles import CONTROL_ROLES, Role
from rollerctl.grasp import ContactType, build_grasp
from rollerctl.model import HandModel, index_of
from rollerctl.params import NOMINAL_SPHERE, joint_name

__all__ = [
    "AXES",
    "EXPECTED_DIFFERENCES",
    "PAPER_TABLE_II",
    "ROLE_CONTACT",
    "AxisResult",
    "classify",
    "control_contact_types",
    "dof_table",
    "joint_basis",
    "main",
    "paper_kind",
    "reachable_twists",
    "render_configurations",
    "render_table",
    "variants",
]

AXES: tuple[str, ...] = ("TX", "TY", "TZ", "RX", "RY", "RZ")

_SUPPORT_DRAG = (
    "finger 3 is a support (CONTROL_ROLES): it constrains only its normal velocity (its "
    "slip and spin are penalised, not forbidden), so T_X with R_Y, a spin of the ball about "
    "finger 3's normal, is reachable at the support's cost; with a soft finger 3 (variant "
    "below) it is none"
)
_POINT_SPIN = (
    "VVH's contacts are point contacts (CONTROL_ROLES): they transmit no spin, so twists "
    "that spin the ball about a contact normal become reachable; with soft fingers "
    "(variant below) they are none"
)
#: Where the model is expected to differ from the paper, and why (docs/kinematics.md).
EXPECTED_DIFFERENCES: dict[tuple[str, str], str] = {
    ("VVV", "TX"): _SUPPORT_DRAG,
    ("VVV", "RY"): _SUPPORT_DRAG,
    ("HHH", "TX"): _SUPPORT_DRAG,
    ("HHH", "RY"): _SUPPORT_DRAG,
    ("VVH", "TX"): _POINT_SPIN,
    ("VVH", "RY"): _POINT_SPIN,
    ("VVH", "RZ"): _POINT_SPIN,
    ("VVH", "TY"): "contacts 1 and 2 lie off the X axis (Fig. 5 pose), so a Y translation "
    "has a normal part at them; the proximal arcs that supply it lift the contacts, coupling "
    "T_Z and R_X. Pure at the on-axis pose (variant below)",
}

_TOL = 1e-7

#: The kinematic contact model of each controller role: a driving soft finger transmits
#: spin (its spin is only penalised in the QP, but a reachable twist must not need it), a
#: point contact does not, a support constrains its normal velocity only.
ROLE_CONTACT: dict[Role, ContactType] = {
    Role.DRIVE: ContactType.SOFT,
    Role.DRIVE_TORSION: ContactType.SOFT,
    Role.DRIVE_POINT: ContactType.POINT,
    Role.SUPPORT: ContactType.SUPPORT,
}


def control_contact_types(name: str) -> dict[int, ContactType]:
    """The contact types the controller uses in configuration ``name`` (CONTROL_ROLES)."""
    roles = CONTROL_ROLES[name]
    return {i: ROLE_CONTACT[r] for i, r in roles.items() if r in ROLE_CONTACT}


@dataclass(frozen=True)
class AxisResult:
    """Classification of one axis: kind, and the axes it couples with."""

    kind: str  # "pure" | "coupled" | "none"
    coupled_with: tuple[str, ...] = ()


def joint_basis(config: Configuration) -> np.ndarray:
    """Columns: the joint-rate directions the configuration uses (9×k).

    H and V fingers: one column per proximal and roller joint. P fingers: one column that
    moves every P pivot at the same rate toward H (finger 2's H is negative: mirrored).
    """
    cols: list[np.ndarray] = []
    sync = np.zeros(9)
    for i in config.used:
        if config.roles[i] == "P":
            sign = -1.0 if i == 2 else 1.0
            sync[index_of(joint_name("pivot", i))] = sign
        else:
            for kind in ("proximal", "roller"):
                col = np.zeros(9)
                col[index_of(joint_name(kind, i))] = 1.0
                cols.append(col)
    if np.any(sync):
        cols.append(sync)
    return np.column_stack(cols)


def reachable_twists(
    name: str,
    model: HandModel | None = None,
    radius: float = NOMINAL_SPHERE.radius,
    grasp: Grasp | None = None,
    types: dict[int, ContactType] | None = None,
) -> np.ndarray:
    """Orthonormal basis (6×k) of the object twists the configuration produces at its grasp.

    The grasp defaults to the configuration's nominal grasp (for VVH: the ball displaced
    along Y by finger 3, as in Fig. 5), the contact types to the controller's
    (:func:`control_contact_types`).
    """
    model = model or HandModel()
    config = configuration(name)
    grasp = grasp or nominal_grasp(name, radius, model=model)
    pose = pose_from_position(grasp.object_position_G)
    cs = contacts(model, grasp.q, Sphere(radius), pose)
    gm = build_grasp(model, cs, types or control_contact_types(name), grasp.object_position_G)
    e = joint_basis(config)
    a = np.hstack((gm.J_h @ e, -gm.G_T))
    _, s, vt = np.linalg.svd(a)
    rank = int(np.sum(s > _TOL * max(1.0, s[0])))
    null = vt[rank:].T  # (k + 6) × (n - rank)
    nu = null[e.shape[1] :]
    if nu.size == 0:
        return np.zeros((6, 0))
    u, sv, _ = np.linalg.svd(nu, full_matrices=False)
    return u[:, sv > _TOL]


def classify(basis: np.ndarray) -> dict[str, AxisResult]:
    """Per-axis classification of a reachable-twist subspace (columns orthonormal)."""
    out: dict[str, AxisResult] = {}
    for k, axis in enumerate(AXES):
        e = np.zeros(6)
        e[k] = 1.0
        proj = basis @ (basis.T @ e) if basis.size else np.zeros(6)
        if np.linalg.norm(proj) < 1e-7:
            out[axis] = AxisResult("none")
        elif np.linalg.norm(proj - e) < 1e-7:
            out[axis] = AxisResult("pure")
        else:
            twist = proj / proj[k]  # least-norm reachable twist with unit e_k component
            others = tuple(AXES[j] for j in range(6) if j != k and abs(twist[j]) > 1e-6)
            out[axis] = AxisResult("coupled", others)
    return out


def dof_table(
    model: HandModel | None = None, radius: float = NOMINAL_SPHERE.radius
) -> dict[str, dict[str, AxisResult]]:
    """The model's Table II: configuration -> axis -> classification."""
    model = model or HandModel()
    return {name: classify(reachable_twists(name, model, radius)) for name in MODES}


def variants(model: HandModel | None = None, radius: float = NOMINAL_SPHERE.radius):
    """What-if contact models and poses against the controller's: name -> classification.

    - soft fingers everywhere (the paper's contact model; VVV T_Y is then none: finger 3's
      proximal arc lifts its contact by (b + r)/a per unit retreat, which only an R_X could
      absorb, and the soft contacts of fingers 1 and 2 forbid it);
    - VVH at the on-axis pose (ball centred on the X axis, finger 3 just touching).
    """
    model = model or HandModel()
    on_axis = nominal_grasp_with(
        "VVH",
        radius,
        model,
        free=("z", "p12", "p3"),
        conditions=("gap1", "gap3", "axial1"),
        fixed={"y": 0.0},
    )
    soft = {1: ContactType.SOFT, 2: ContactType.SOFT, 3: ContactType.SOFT}
    return {
        "VVV, soft fingers": classify(reachable_twists("VVV", model, radius, types=soft)),
        "VVH, soft fingers": classify(reachable_twists("VVH", model, radius, types=soft)),
        "HHH, soft fingers": classify(reachable_twists("HHH", model, radius, types=soft)),
        "VVH, ball on the X axis": classify(reachable_twists("VVH", model, radius, grasp=on_axis)),
    }


def render_configurations(out_dir: str, radius: float = NOMINAL_SPHERE.radius) -> list[str]:
    """Render the nominal grasp of every configuration (PyBullet TinyRenderer) to PNGs.

    Writes ``config_<name>.png`` per configuration and ``configurations.png``, a 3×2 sheet.
    """
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.image as mpimg
    import matplotlib.pyplot as plt

    from rollerctl.sim.snapshot import render_png

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    model = HandModel()
    paths = []
    fig, axes = plt.subplots(2, 3, figsize=(12, 6.4))
    for ax, name in zip(axes.ravel(), MODES, strict=True):
        grasp = nominal_grasp(name, radius, model=model)
        path = out / f"config_{name}.png"
        render_png(
            grasp.q_by_name,
            (grasp.object_position_G, grasp.object_orientation_xyzw),
            path,
            width=400,
            height=300,
        )
        paths.append(str(path))
        ax.imshow(mpimg.imread(path))
        ax.set_title(name)
        ax.axis("off")
    fig.tight_layout()
    sheet = out / "configurations.png"
    fig.savefig(sheet, dpi=80)
    plt.close(fig)
    paths.append(str(sheet))
    return paths


def paper_kind(name: str, axis: str) -> str:
    """The paper's entry reduced to its kind: pure / coupled / none."""
    entry = PAPER_TABLE_II[name].get(axis)
    return "none" if entry is None else entry.split(":")[0]


def _cell(result: AxisResult) -> str:
    if result.kind == "pure":
        return "✓"
    if result.kind == "coupled":
        return "✓" + "".join(result.coupled_with)
    return "·"


def _paper_cell(name: str, axis: str) -> str:
    entry = PAPER_TABLE_II[name].get(axis)
    if entry is None:
        return "·"
    return "✓" if entry == "pure" else "✓" + entry.split(":")[1]


def render_table(table: dict[str, dict[str, AxisResult]]) -> str:
    """Model and paper side by side; ``*`` marks every cell whose kind differs."""
    head = "config | " + " ".join(f"{a:^10}" for a in AXES)
    lines = ["model vs paper (model/paper per cell, * = differs)", head, "-" * len(head)]
    diffs = []
    for name in MODES:
        cells = []
        for axis in AXES:
            m, p = _cell(table[name][axis]), _paper_cell(name, axis)
            mark = "*" if table[name][axis].kind != paper_kind(name, axis) else " "
            cells.append(f"{m + '/' + p + mark:^10}")
            if mark == "*":
                why = EXPECTED_DIFFERENCES.get((name, axis), "see docs/kinematics.md")
                diffs.append(
                    f"  * {name} {axis}: model {table[name][axis].kind}, paper "
                    f"{paper_kind(name, axis)} — {why}"
                )
        lines.append(f"{name:<6} | " + " ".join(cells))
    lines.append("")
    lines += (
        ["differences:", *diffs] if diffs else ["no differences: the model reproduces Table II"]
    )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """``rollerctl analyze dof [--json] [--radius M]``."""
    parser = Parser(prog="rollerctl analyze", description=__doc__.splitlines()[0])
    parser.add_argument(
        "what",
        choices=["dof", "figures"],
        help="dof: reachable object twists (Table II); figures: render each nominal grasp",
    )
    parser.add_argument("--out", type=output_dir, default="docs/img", help="figures: output folder")
    parser.add_argument("--json", action="store_true", help="machine-readable output")
    parser.add_argument(
        "--radius",
        type=positive_float,
        default=NOMINAL_SPHERE.radius,
        help="sphere R [m]",
    )
    args = parser.parse_args(argv)
    if args.what == "figures":
        for path in render_configurations(args.out, args.radius):
            print(f"wrote {path}")
        return 0
    table = dof_table(radius=args.radius)
    if args.json:
        out = {"configs": {n: {a: table[n][a].kind for a in AXES} for n in MODES}}
        json.dump(out, sys.stdout)
        sys.stdout.write("\n")
    else:
        print(render_table(table))
        print("\nwhat-if contact models and poses:")
        for label, res in variants(radius=args.radius).items():
            cells = " ".join(f"{a}:{_cell(res[a])}" for a in AXES)
            print(f"  {label:<26} {cells}")
    return 0
