"""The cumulative contact number Z(tol) of a jamming certificate (PNG, matplotlib Agg)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from morphopack.analysis.atomic import atomic_path  # noqa: E402


def plot_contact_curve(certificate: dict, path) -> None:
    """Write a PNG of Z(tol) against the relative gap tolerance, the chosen tolerance marked.

    ``certificate`` is :meth:`~morphopack.analysis.jamming_certificate.JammingCertificate.as_dict`
    of an automatic certificate (its ``contact_curve``). Z = 2d = 6 (an
    isostatic frictionless network) and Z = d + 1 = 4 (the fewest contacts
    that hold a sphere) are drawn for reference.
    """
    curve = certificate["contact_curve"]
    fig, ax = plt.subplots(figsize=(5.2, 3.8))
    ax.semilogx(curve["tolerance"], curve["z_all"], color="C0", lw=1.5, label="Z(tol), all spheres")
    ax.axhline(6.0, color="0.4", lw=0.8, ls="--", label="2d = 6 (isostatic)")
    ax.axhline(4.0, color="0.6", lw=0.8, ls=":", label="d + 1 = 4")
    verdict = "jammed" if certificate["jammed"] else "not jammed"
    ax.axvline(certificate["tolerance"], color="C3", lw=1.0,
               label=f"tolerance {certificate['tolerance']:.2g} ({verdict}, Z_nr {certificate['z_backbone']:.3g})")
    ax.set_xlabel("relative gap tolerance  (d − r_i − r_j) / (r_i + r_j)")
    ax.set_ylabel("contacts per sphere")
    ax.set_title("Cumulative contact number")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=130)
    plt.close(fig)
