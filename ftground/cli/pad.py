"""`ftground pad`: the landing pad — print files and the layout file the detector reads."""

from __future__ import annotations

from pathlib import Path

import typer

from ftground.cli.common import fail, print_json, user_errors

app = typer.Typer(help="The landing pad: nested ArUco markers on a white board, printed at true scale.",
                  no_args_is_help=True)


@app.command("generate")
def generate(
    out: Path = typer.Option(..., "--out", help="Folder to write pad.pdf, pad.svg, pad.png and pad.yaml into "
                             "(created if missing; files already there are kept unless --force)."),
    force: bool = typer.Option(False, "--force", help="Replace pad files already in the --out folder."),
    outer_id: int = typer.Option(16, "--outer-id", help="Id of the outer marker in the dictionary. With a centred "
                                 "inner marker its four central cells must be white (DICT_4X4_50: 16 or 45)."),
    outer_mm: float = typer.Option(640.0, "--outer-mm", help="Side of the outer marker in mm, black border included."),
    inner_id: int = typer.Option(0, "--inner-id", help="Id of the inner marker, printed at the outer one's centre."),
    inner_mm: float = typer.Option(108.0, "--inner-mm", help="Side of the inner marker in mm, black border included; "
                                   "smaller than the outer marker's white centre."),
    dictionary: str = typer.Option("DICT_4X4_50", "--dict", help="OpenCV ArUco dictionary of both markers, "
                                   "e.g. DICT_4X4_50, DICT_5X5_100, DICT_APRILTAG_36h11."),
    board_mm: float = typer.Option(800.0, "--board-mm", help="Side of the white board in mm; the white around the "
                                   "outer marker is its quiet zone."),
    tile: str = typer.Option("none", "--tile", help="none: pad.pdf is one page the size of the sheet (for a plotter "
                             "or print shop); a4 or a3: pad.pdf holds the sheet cut into pages at true scale, "
                             "to trim and tape together."),
    overlap_mm: float = typer.Option(10.0, "--overlap-mm", help="With --tile: mm of the sheet that neighbouring "
                                     "pages both show."),
    png_px_per_mm: float = typer.Option(2.0, "--png-px-per-mm", help="Resolution of the pad.png preview, pixels per mm."),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object (files, bytes, pages, layout) as the "
                                  "last line."),
) -> None:
    """Write the landing pad: pad.pdf and pad.svg (vector, true scale), a pad.png preview and pad.yaml.

    All sizes on the command line are in millimetres (mm); pad.yaml holds the same layout in metres for the detector.

    Print the PDF or SVG at 100 % (actual size, no "fit to page") and check the 100 mm scale bar with a ruler: the distances the detector measures scale with the print.
    """

    from ftground.padgen import generate as write_pad
    from ftground.padgen import layout_from_options
    from onboard.vision.pad import PadError

    with user_errors():
        try:
            layout = layout_from_options(outer_id, outer_mm, inner_id, inner_mm, dictionary, board_mm)
            result = write_pad(layout, out, tile=tile, overlap_mm=overlap_mm, png_px_per_mm=png_px_per_mm,
                               force=force)
        except PadError as exc:
            fail(str(exc))
    for w in result.warnings:
        typer.echo(f"warning: {w}", err=True)
    if json_out:
        print_json(result.to_dict(layout))
        return
    w_mm, h_mm = result.sheet_mm
    if result.tiles is None:
        pdf_what = f"1 page, {w_mm:.1f} x {h_mm:.1f} mm"
    else:
        t = result.tiles
        pdf_what = (f"{t.pages} {t.paper.upper()} {t.orientation} pages, {t.rows} rows x {t.cols} columns, "
                    f"overlap {t.overlap_mm:g} mm")
    typer.echo(f"wrote {result.files['pdf']} ({pdf_what}, {result.bytes['pdf']} bytes)")
    typer.echo(f"wrote {result.files['svg']} ({w_mm:.1f} x {h_mm:.1f} mm, {result.bytes['svg']} bytes)")
    typer.echo(f"wrote {result.files['png']} (preview, {result.png_px_per_mm:g} px/mm, {result.bytes['png']} bytes)")
    typer.echo(f"wrote {result.files['yaml']} (layout for the detector, metres)")
    typer.echo("print at 100 % (actual size, no fit to page) and check the 100 mm scale bar")
