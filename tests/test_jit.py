"""orthopost._jit: the shared numba options, and numba kept out of start-up."""
import subprocess
import sys

import numpy as np

from orthopost._jit import kernel


@kernel
def _ratio(a, b):
    out = np.empty(a.shape[0])
    for i in range(a.shape[0]):
        out[i] = a[i] / b[i]
    return out


def test_kernel_divides_like_numpy():
    # error_model="numpy": 1/0 is inf and 0/0 NaN, as numpy gives, not ZeroDivisionError
    a = np.array([1.0, -1.0, 0.0, 3.0])
    b = np.array([0.0, 0.0, 0.0, 7.0])
    with np.errstate(divide="ignore", invalid="ignore"):
        expected = a / b
    np.testing.assert_array_equal(_ratio(a, b), expected)


def test_start_up_does_not_import_numba():
    code = ("import sys\n"
            "from click.testing import CliRunner\n"
            "import orthopost, orthopost.cli\n"
            "r = CliRunner().invoke(orthopost.cli.main, ['--help'])\n"
            "assert r.exit_code == 0, r.output\n"
            "print('numba' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_numba_starts_without_scipy_linalg():
    """numba's BLAS probe is kept from importing scipy.linalg (orthopost._jit._numba): a
    check runs its kernels (loaded or compiled) without it; a process that has
    scipy.linalg loaded already keeps numba's BLAS."""
    code = ("import sys\n"
            "import orthopost\n"
            "r = orthopost.check('samples/programs/pocket.ngc', stream=True)\n"
            "import numba.np.arraymath as am\n"
            "print(r.verdict, 'scipy.linalg' in sys.modules, am._HAVE_BLAS,\n"
            "      sys.modules.get('scipy.linalg.cython_blas', 0) is None)\n")
    from tests.conftest import ROOT

    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=ROOT)
    assert out.stdout.split() == ["pass", "False", "False", "False"]
    code = ("import scipy.linalg\n"
            "import numpy as np\n"
            "from orthopost._jit import _numba\n"
            "dot = _numba().njit(lambda a, b: np.dot(a, b))\n"
            "print(dot(np.ones(3), np.ones(3)))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=ROOT)
    assert out.stdout.strip() == "3.0"
