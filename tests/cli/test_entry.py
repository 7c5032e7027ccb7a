"""The console script's entry point: a Ctrl-C while the CLI is being imported."""
import subprocess
import sys

# Runs orthopost._entry.main with the import of orthopost.cli interrupted, as a SIGINT landing
# while click and the command table load would interrupt it.
_INTERRUPT_THE_IMPORT = r"""
import builtins, sys
real = builtins.__import__
def interrupting(name, globals=None, locals=None, fromlist=(), level=0):
    if name == "cli" and level == 1 or name == "orthopost.cli":
        raise KeyboardInterrupt
    return real(name, globals, locals, fromlist, level)
builtins.__import__ = interrupting
sys.argv = ["orthopost", "--help"]
from orthopost._entry import main
main()
"""


def test_ctrl_c_while_the_cli_imports_is_one_line_and_exit_130():
    out = subprocess.run([sys.executable, "-c", _INTERRUPT_THE_IMPORT], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 130, out.stderr
    assert "Traceback" not in out.stderr
    assert out.stderr.startswith("orthopost: interrupted")


def test_python_m_and_the_script_run_the_same_entry():
    out = subprocess.run([sys.executable, "-m", "orthopost", "--version"], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0 and "orthopost, version" in out.stdout
    import tomllib
    from tests.conftest import ROOT
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    assert scripts["orthopost"] == "orthopost._entry:main"


def test_commands_run_with_one_blas_thread(tmp_path):
    """The CLI limits numpy's BLAS to one thread (orthopost/cli/__init__.py) before a
    command runs; threadpoolctl's own report, asked from inside the command, is the oracle."""
    import ast
    import subprocess
    import sys

    code = ("import threadpoolctl, orthopost.cli as c, orthopost.cli.check as k\n"
            "orig = k.command.callback\n"
            "def spy(*a, **kw):\n"
            "    print('BLAS', [i['num_threads'] for i in threadpoolctl.threadpool_info()\n"
            "                   if i['user_api'] == 'blas'])\n"
            "    raise SystemExit(0)\n"
            "k.command.callback = spy\n"
            "c.main(['check', 'x.ngc'])\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, cwd=tmp_path, check=False)
    assert out.returncode == 0, out.stderr
    line = next(x for x in out.stdout.splitlines() if x.startswith("BLAS"))
    counts = ast.literal_eval(line[5:])  # the list of ints the child printed
    assert counts and all(n == 1 for n in counts)


def test_the_entry_ends_like_a_normal_exit(tmp_path):
    """The entry skips the interpreter's teardown (orthopost._entry.finish) but keeps what
    a normal exit does: the command's exit code, stdout and stderr flushed (also when
    piped), atexit functions run, and a SystemExit message printed with status 1."""
    from tests.conftest import SAMPLES

    run = [sys.executable, "-m", "orthopost"]
    ok = subprocess.run([*run, "check", str(SAMPLES / "pocket.ngc"), "--json", str(tmp_path / "r.json")],
                        capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0 and "PASS" in ok.stderr and (tmp_path / "r.json").read_text()
    bad = subprocess.run([*run, "check", str(tmp_path / "missing.ngc")], capture_output=True,
                         text=True, timeout=120)
    assert bad.returncode == 2 and "IO001" in bad.stderr
    shown = subprocess.run([*run, "machine", "show"], capture_output=True, text=True, timeout=120)
    assert shown.returncode == 0 and "orthoglide" in shown.stdout
    code = ("import atexit, sys\n"
            "atexit.register(lambda: print('atexit ran', flush=True))\n"
            "from orthopost._entry import finish\n"
            "print('buffered', end='')\n"
            "finish(sys.argv[1] if sys.argv[1] == 'words' else int(sys.argv[1]))\n")
    for arg, status in (("0", 0), ("3", 3), ("words", 1)):
        out = subprocess.run([sys.executable, "-c", code, arg], capture_output=True, text=True,
                             timeout=60)
        assert out.returncode == status
        assert out.stdout == "bufferedatexit ran\n"
        assert out.stderr == ("words\n" if arg == "words" else "")
