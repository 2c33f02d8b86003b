#!/usr/bin/env python3
"""Pins the Table 2 and Table 3 lock-step campaigns after a change that is meant to change
their logs: rewrites tests/data/paper-table-digests.txt (SHA-256 of every run CSV) and the
two tables of docs/results.md from fresh runs. Run it from the repository root after
`cargo build --release`, and say in the commit why the logs changed.
    python3 docs/pin-tables.py"""
import hashlib, pathlib, re, shutil, subprocess, sys, tempfile

root = pathlib.Path(__file__).resolve().parent.parent
bin_ = root / "target/release/hivc-bench"
out = pathlib.Path(tempfile.mkdtemp(prefix="hivc-pin-"))
lines = [l for l in (root / "tests/data/paper-table-digests.txt").read_text().splitlines() if l.startswith("#")]
doc = (root / "docs/results.md").read_text()
for table in ["table2", "table3"]:
    d = out / table
    r = subprocess.run([str(bin_), "run", f"bench-profiles/paper-{table}.toml", "--out", str(d), "--lockstep"],
                       cwd=root, capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"{table}: {r.stderr}")
    for csv in sorted(d.glob("run-*.csv")):
        lines.append(f"{table} {hashlib.sha256(csv.read_bytes()).hexdigest()}  {csv.name}")
    rows = []
    for l in r.stdout.splitlines():
        if not l.strip() or l.startswith("outputs:"):
            break
        rows.append(re.sub(r"\s*validity$", "", l.rstrip()))
    marker = f": {table} -->\n```\n"
    i = doc.index(marker) + len(marker)
    j = doc.index("```", i)
    doc = doc[:i] + "\n".join(rows) + "\n" + doc[j:]
(root / "tests/data/paper-table-digests.txt").write_text("\n".join(lines) + "\n")
(root / "docs/results.md").write_text(doc)
shutil.rmtree(out)
print("pinned: tests/data/paper-table-digests.txt and the tables of docs/results.md")
