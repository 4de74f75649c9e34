"""Make the colcon install space visible to the workspace's virtual environment.

Writes ``surveillance_workspace.pth`` into the venv's site-packages, naming every
package's ``install/<pkg>/lib/pythonX.Y/site-packages``, so ``.venv/bin/python -m
surveillance_synth`` works without sourcing anything; links the console script
``surveillance-synth`` into ``.venv/bin``; compiles the installed modules to bytecode, as
pip and dpkg do on install (colcon's ament_python install does not, and with
``PYTHONDONTWRITEBYTECODE`` set every command would compile its modules afresh: about
0.1 s of a 0.3 s ``solve``).
"""

import compileall
import sys
import sysconfig
from pathlib import Path


def main(install: Path) -> int:
    """Write the .pth file and the console-script link for ``install``."""
    version = f"python{sys.version_info.major}.{sys.version_info.minor}"
    paths = sorted(
        str(p.resolve()) for p in install.glob(f"*/lib/{version}/site-packages") if p.is_dir()
    )
    if not paths:
        print(f"link_install.py: no package site-packages under {install}", file=sys.stderr)
        return 2
    pth = Path(sysconfig.get_paths()["purelib"]) / "surveillance_workspace.pth"
    pth.write_text("".join(f"{p}\n" for p in paths))
    for p in paths:
        if not compileall.compile_dir(p, quiet=1, workers=0):
            print(f"link_install.py: some module under {p} does not compile", file=sys.stderr)
            return 2
    script = install / "surveillance_synth" / "lib" / "surveillance_synth" / "surveillance-synth"
    link = Path(sys.prefix) / "bin" / "surveillance-synth"
    if script.exists():
        link.unlink(missing_ok=True)
        link.symlink_to(script.resolve())
    return 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1])))
