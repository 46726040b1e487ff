"""`ibvs.jit.njit`: numba's, made at the first call of a compiled function."""

import subprocess
import sys
import textwrap


def test_a_kernel_is_numbas_from_the_first_call_and_finds_the_kernels_it_imported(tmp_path):
    (tmp_path / "first.py").write_text(textwrap.dedent("""
        from ibvs.jit import njit

        @njit(cache=False)
        def add_one(x):
            return x + 1.0
    """))
    (tmp_path / "second.py").write_text(textwrap.dedent("""
        from first import add_one
        from ibvs.jit import njit

        @njit
        def twice_plus_two(x):
            return 2.0 * add_one(x)
    """))
    script = textwrap.dedent("""
        import sys
        import first, second
        assert "numba" not in sys.modules
        assert second.add_one.py_func(1.0) == 2.0 and "numba" not in sys.modules
        assert second.twice_plus_two(1.5) == 5.0  # compiled against first's add_one
        import numba.core.registry
        dispatcher = numba.core.registry.CPUDispatcher
        assert type(first.add_one) is dispatcher and type(second.add_one) is dispatcher
        assert type(second.twice_plus_two) is dispatcher
        assert second.twice_plus_two.signatures and first.add_one.signatures

        from ibvs.jit import njit
        @njit
        def later(x):
            return second.twice_plus_two(x) - 1.0
        assert type(later) is dispatcher and later(1.5) == 4.0
        print("ok")
    """)
    result = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True,
                            text=True, timeout=120)
    assert result.stdout.strip() == "ok", result.stderr


def test_a_kernel_pickles_by_name_and_a_private_probe_imports_nothing(tmp_path):
    (tmp_path / "kernels.py").write_text(textwrap.dedent("""
        from ibvs.jit import njit

        @njit(cache=False)
        def square(x):
            return x * x
    """))
    script = textwrap.dedent("""
        import copy, pickle, sys
        import kernels
        assert not hasattr(kernels.square, "_pytestfixturefunction")
        assert pickle.loads(pickle.dumps(kernels.square)) is kernels.square
        assert copy.deepcopy(kernels.square) is kernels.square
        assert "numba" not in sys.modules
        assert pickle.loads(pickle.dumps(kernels.square))(3.0) == 9.0
        assert pickle.loads(pickle.dumps(kernels.square)) is kernels.square  # numba's now
        print("ok")
    """)
    result = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True,
                            text=True, timeout=120)
    assert result.stdout.strip() == "ok", result.stderr


def test_a_kernel_a_module_still_holds_after_the_switch_compiles_as_its_dispatcher(tmp_path):
    """A module that imported a kernel while another thread switched (after that thread's walk
    of the modules) still holds the Kernel: a kernel calling it compiles all the same."""
    (tmp_path / "pair.py").write_text(textwrap.dedent("""
        from ibvs.jit import njit

        @njit(cache=False)
        def inner(x):
            return x + 1.0

        @njit(cache=False)
        def outer(x):
            return 2.0 * inner(x)
    """))
    script = textwrap.dedent("""
        import pair
        from ibvs.jit import Kernel
        held = [pair.inner]  # in a list: the switch replaces kernels in modules' globals only
        assert pair.inner(1.0) == 2.0  # the switch: pair.inner is numba's dispatcher now
        pair.inner = held[0]  # as a module that copied it during the switch holds it
        assert type(pair.inner) is Kernel and pair.outer(1.0) == 4.0
        print("ok")
    """)
    result = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True,
                            text=True, timeout=120)
    assert result.stdout.strip() == "ok", result.stderr
