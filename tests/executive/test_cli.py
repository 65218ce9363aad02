import subprocess
import sys

from executive.run import main


def test_help_answers():
    r = subprocess.run([sys.executable, "-m", "executive.run", "--help"], capture_output=True, text=True)
    assert r.returncode == 0
    assert "--tree" in r.stdout


def test_unknown_tree_lists_known(capsys):
    assert main(["--tree", "fold_sock"]) == 2
    err = capsys.readouterr().err
    assert "fold_sock" in err and "fold_tshirt" in err and "fold_towel" in err
