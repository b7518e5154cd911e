"""``hexmap fix MESH -o OUT``: remove unreferenced points, reorder mirrored hexahedra and
(``--merge-duplicates``) merge duplicate points — what ``hexmap check`` reports but no
geometry needs.

With none of ``--unreferenced``, ``--mirrored``, ``--merge-duplicates`` given, the two
repairs that never change the solid run (unreferenced points, mirrored cells); naming any
runs only those named.  Prints what was found and changed (``--json``: the
:class:`hexmap.FixReport`); what was found but not repaired is reported too.  Point data is
renumbered with the points, cell data stays per cell (8-component arrays such as
``weights`` are permuted with mirrored corners), other cells and the file's cell ids are
kept.  OUT is written atomically and never over MESH.  Exit code 0 (written, also when
nothing needed fixing), 2 could not run.
"""

import sys

from ._common import (
    add_common,
    dropped_arrays,
    dump_json,
    guard_output,
    info,
    renumbered_note,
    sets_note,
    skipped_note,
    structured_output,
)


def add_arguments(parser):
    parser.add_argument("mesh", metavar="MESH", help="mesh file (.vtu, .vtk, .msh, ...)")
    parser.add_argument("-o", "--output", metavar="OUT", required=True,
                        help="repaired mesh (any format hexmap writes; never MESH itself)")
    parser.add_argument("--unreferenced", action="store_true",
                        help="remove points no cell uses (renumbering the others and their "
                             "point data)")
    parser.add_argument("--mirrored", action="store_true",
                        help="reorder mirrored (inverted: signed volume < 0) hexahedra into "
                             "VTK's order: quads 0123 and 4567 swapped, or read in scikit-fem's "
                             "MeshHex order, whichever makes the cell Configuration 1")
    parser.add_argument("--merge-duplicates", action="store_true",
                        help="merge points at the same place (the duplicates of hexmap check) "
                             "into the lowest id; connects cells that touch there.  With none "
                             "of these three flags, --unreferenced and --mirrored run; naming "
                             "any runs only those named (all three: --unreferenced --mirrored "
                             "--merge-duplicates)")
    add_common(parser)


def _chosen(args):
    named = args.unreferenced or args.mirrored or args.merge_duplicates
    if not named:
        return {"unreferenced": True, "mirrored": True, "merge_duplicates": False}
    return {"unreferenced": args.unreferenced, "mirrored": args.mirrored,
            "merge_duplicates": args.merge_duplicates}


def run(args):
    import hexmap
    from hexmap.errors import InvalidArgumentError
    from hexmap.io import WRITE_FORMATS
    from hexmap.mesh.repair import fix_mesh

    guard_output(args.output, args.mesh, what="-o")
    suffix = "." + args.output.rsplit(".", 1)[-1].lower() if "." in args.output else ""
    if suffix not in WRITE_FORMATS:
        raise InvalidArgumentError(f"-o {args.output}: unknown output format; give one of "
                                   f"{', '.join(WRITE_FORMATS)}.")
    chosen = _chosen(args)
    mesh = hexmap.read(args.mesh)
    if not mesh.other_cells:            # with them, hexmap.write says why .vts cannot
        structured_output(args.output, mesh)
    fixed, report = fix_mesh(mesh, **chosen)
    hexmap.write(args.output, fixed, overwrite_protect=[args.mesh])
    d = dict(report.to_dict(), input=args.mesh, output=args.output, repairs=chosen,
             dropped=dropped_arrays(args.output, fixed),
             skipped_cells=dict(fixed.skipped_cells),
             skipped_note=skipped_note(fixed, args.output),
             sets_note=sets_note(fixed, args.output),
             renumbered_note=renumbered_note(fixed, args.output))
    if args.json:
        dump_json(d)
    else:
        sys.stdout.write(summary(d))
    info(args, f"wrote {args.output}")
    return 0


def summary(d):
    """The human summary (what ``hexmap fix`` prints without ``--json``)."""
    r = d["repairs"]
    lines = [f"hexmap fix {d['input']} -> {d['output']}",
             f"  points      {d['n_points_before']} -> {d['n_points_after']}; hexahedra "
             f"{d['n_cells']} (kept, with their cell data and file ids)"]

    def line(label, found, done, asked, flag, ids, what, left=None):
        shown = ", ".join(map(str, ids[:10])) + (" ..." if found > 10 else "")
        if not found:
            return f"  {label:<22} none"
        if asked:
            return f"  {label:<22} {found} found, {done} {what} ({shown})"
        left = found if left is None else left
        return f"  {label:<22} {found} found, {left} left as they are (pass {flag}): {shown}"

    lines.append(line("unreferenced points", d["n_unreferenced"], d["removed_unreferenced"],
                      r["unreferenced"], "--unreferenced", d["unreferenced_ids"], "removed"))
    lines.append(line("mirrored cells", d["n_mirrored"], d["reordered_mirrored"],
                      r["mirrored"], "--mirrored", d["mirrored_cells"], "reordered"))
    if d["reordered_mirrored"]:
        how = ", ".join(f"{n} as {k}" for k, n in d["reorderings"].items() if n)
        lines.append(f"  {'':<22} corner orders read: {how}"
                     + (f"; {d['n_mirrored_left_unusable']} still outside Configuration 1 "
                        "(hexmap check says why)" if d["n_mirrored_left_unusable"] else ""))
    if d["n_duplicates"] and not r["merge_duplicates"] and not d["n_duplicates_left"]:
        lines.append(f"  {'duplicate points':<22} {d['n_duplicates']} found, all unreferenced "
                     "(removed with them)")
    else:
        lines.append(line("duplicate points", d["n_duplicates"], d["merged_duplicates"],
                          r["merge_duplicates"], "--merge-duplicates", d["duplicate_ids"],
                          "merged", left=d["n_duplicates_left"]))
    if d["conflicting_point_data"]:
        said = ", ".join(f"{k} ({n} points)" for k, n in d["conflicting_point_data"].items())
        lines.append(f"  warning: merged points had other point data than the point kept: "
                     f"{said}; the lowest id's values were kept")
    if d["n_collapsed_cells"]:
        lines.append(f"  warning: {d['n_collapsed_cells']} cells use one point twice after "
                     "merging (degenerate); check them with hexmap check")
    dropped = d.get("dropped", {})
    for where in ("point_data", "cell_data"):
        if dropped.get(where):
            lines.append(f"  warning: the format of {d['output']} keeps no "
                         f"{where.replace('_', ' ')}; not written: "
                         f"{', '.join(dropped[where])} (write .vtu, .msh, .xdmf or .med to "
                         "keep them)")
    for note in ("skipped_note", "sets_note", "renumbered_note"):
        if d.get(note):
            lines.append(f"  {d[note]}")
    lost = any(dropped.values())
    lines.append("result: " + ("changed" if d["changed"] else
                               "nothing to fix; OUT is a copy" + (" without those arrays"
                                                                   if lost else "")))
    return "\n".join(lines) + "\n"
