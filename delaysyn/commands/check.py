"""`delaysyn check PROBLEM CERT.npz`: the independent proof of a saved certificate."""

from __future__ import annotations

import click

from delaysyn.commands._common import EXIT_NOT_CERTIFIED, _fail, _load, checked, console, shown, write
from delaysyn.errors import DelaysynError


@click.command()
@click.argument("problem", type=click.Path(dir_okay=False))
@click.argument("certificate", type=click.Path(dir_okay=False))
@click.option("-o", "--output", type=str, help="Write the proof's numbers as JSON.")
def check(problem: str, certificate: str, output: str | None) -> None:
    """Prove Theorem 1 from a certificate saved by `analyse --certificate`, in ball arithmetic.

    Shares nothing with the solver but the problem loader: it encloses the Gram data and the
    residual kernels, rebuilds (33)-(35) from the saved matrices and proves each definite.
    Prints "proof" (exit 0) or the step that fails (exit 1).
    """
    out = checked(output, "--output", (problem, certificate))
    try:
        from delaysyn.proof.certificate_file import read_certificate
        from delaysyn.proof.theorem import prove

        pb = _load(problem)
        cert = read_certificate(certificate)
        result = prove(pb, cert)
    except DelaysynError as err:
        _fail(err.with_context(file=problem))
    _show(pb.name, cert, result)
    if out is not None:
        from delaysyn.outputs import write_json

        write(write_json, out, {"problem": pb.name, "certificate": certificate, **result.to_dict()})
        if not (out.is_stdout or out.discard):
            console().print(f"written: {shown(out.shown)}", markup=False)
    if not result.proven:
        raise SystemExit(EXIT_NOT_CERTIFIED)


def _show(name: str, cert, result) -> None:
    from rich.table import Table

    con = console()
    t = Table(title=f"{name}: Theorem 1 on [{cert.r1:g}, {cert.r2:g}], ball arithmetic")
    t.add_column("condition")
    t.add_column("proven lower bound of the smallest eigenvalue", justify="right")
    for k, v in result.lower.items():
        t.add_row(k, f"{v:.3e}" if v > 0 else "not proven")
    con.print(t)
    worst = max(result.orthonormality, default=0.0)
    con.print(f"  Gram factors orthonormal to {worst:.1e} (enclosed; taken into the Lemma weights)")
    if result.residual is not None:
        r = result.residual
        con.print(
            f"  residual kernels (L2 bounds): x' {r.dx:.1e}, z {r.dz:.1e}, eta {r.de:.1e}, "
            f"d/dt eta {r.dD:.1e}"
        )
    verdict = "proof" if result.proven else f"not proven: {result.reason}"
    con.print(f"{verdict} ({result.seconds:.2f} s)", markup=False)
