#!/usr/bin/env python3
"""Each product's layout is known to the module that owns it and to no other (docs/architecture.md).

For every product, the dataset paths that make its layout may appear in library and app sources
only under the owning module's folder: everyone else reads and writes it through that module's
reader and writer. Prints every stray place and exits 1; exits 0 when each layout has one owner.
    check_owners.py SOURCE_DIR
"""
import pathlib
import sys

# product: (owning module, literals of its layout as they stand in C++ sources)
PRODUCTS = {
    "dem_run (DEM run file)": ("dem", ['"fields/', '"tracers/']),
    "piv_field (PIV field)": ("piv", ['"mean/', '"velocity/', '"std/']),
    "ptv_tracks (PTV tracks)": ("ptv", ['"tracks/']),
    "bed_height (bed height)": ("ptv", ['"raw_height"']),
}
# Library and app code; tests may build fixtures by hand.
FOLDERS = ["core", "piv", "calibration", "ptv", "dem", "synth", "compare", "apps"]


def main() -> int:
    root = pathlib.Path(sys.argv[1])
    sources = [p for folder in FOLDERS for p in (root / folder).rglob("*")
               if p.suffix in (".cpp", ".h")]
    if not sources:
        print(f"check_owners: no sources under {root}")
        return 1
    stray = []
    for product, (owner, literals) in PRODUCTS.items():
        found_in_owner = False
        for path in sources:
            text = path.read_text(errors="replace")
            hits = [lit for lit in literals if lit in text]
            if not hits:
                continue
            module = path.relative_to(root).parts[0]
            if module == owner:
                found_in_owner = True
            else:
                stray.append(f"{path.relative_to(root)}: {', '.join(hits)} ({product}, owned by {owner}/)")
        if not found_in_owner:
            stray.append(f"{product}: no source in {owner}/ holds its layout (the table is stale)")
    for line in stray:
        print(line)
    print(f"check_owners: {len(PRODUCTS)} products, {len(sources)} sources, {len(stray)} stray places")
    return 1 if stray else 0


if __name__ == "__main__":
    sys.exit(main())
