"""ted_array_driver.executables: a SIGINT during the imports ends the program quietly.

Each case imports a module written here, in a Python process of its own (signals and
pytest's own SIGINT handling stay apart), through ``import_main`` as every installed
executable does. The module sends itself the SIGINT while it is being imported, as Ctrl-C
or a launcher's stop does at that moment of a start.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

INTERRUPTED = 7
#: Import ``fake`` the way the executables do, then say what SIGINT does afterwards.
RUN = textwrap.dedent(f"""
    import signal, sys
    sys.path.insert(0, sys.argv[1])
    from ted_array_driver.executables import import_main
    main = import_main('fake', {INTERRUPTED})
    print('main', main(), signal.getsignal(signal.SIGINT) is signal.default_int_handler)
""")
#: The SIGINT arrives during the module's import; the handler runs at the next bytecode.
SIGINT_NOW = 'import os, signal, time\nos.kill(os.getpid(), signal.SIGINT)\ntime.sleep(5)\n'
MODULES = {
    # pybind11's module initialisation (rclpy's _rclpy_pybind11) wraps the interrupt.
    'wrapped by an extension': textwrap.dedent("""
        try:
            {sigint}
        except KeyboardInterrupt as exc:
            raise ImportError('initialization failed') from exc
    """),
    'raised as it is': SIGINT_NOW,
    'swallowed by a library': textwrap.dedent("""
        try:
            {sigint}
        except KeyboardInterrupt:
            pass
        def main():
            return 'ran'
    """),
}


def run_fake(tmp_path: Path, source: str, ignore_sigint: bool = False
             ) -> subprocess.CompletedProcess[str]:
    (tmp_path / 'fake.py').write_text(source)

    def ignore() -> None:
        signal.signal(signal.SIGINT, signal.SIG_IGN)   # inherited across exec, as from `&`

    return subprocess.run([sys.executable, '-c', RUN, str(tmp_path)], capture_output=True,
                          text=True, timeout=60, preexec_fn=ignore if ignore_sigint else None)


def indented(snippet: str) -> str:
    return textwrap.indent(snippet, '    ').strip()


@pytest.mark.parametrize('ignore_sigint', [False, True],
                         ids=['sigint default', 'inherited ignored'])
@pytest.mark.parametrize('how', list(MODULES))
def test_a_sigint_during_the_imports_exits_with_the_interrupted_code(tmp_path, how,
                                                                     ignore_sigint) -> None:
    source = MODULES[how].format(sigint=indented(SIGINT_NOW))
    done = run_fake(tmp_path, source, ignore_sigint)
    assert done.returncode == INTERRUPTED, done.stderr
    assert 'Traceback' not in done.stderr and 'main' not in done.stdout


def test_without_a_sigint_main_runs_and_sigint_is_pythons_default_after(tmp_path) -> None:
    done = run_fake(tmp_path, "def main():\n    return 'ran'\n", ignore_sigint=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ['main', 'ran', 'True']


def test_an_import_that_fails_on_its_own_still_fails_with_its_error(tmp_path) -> None:
    done = run_fake(tmp_path, "raise ImportError('no such library')\n")
    assert done.returncode == 1
    assert 'ImportError: no such library' in done.stderr
