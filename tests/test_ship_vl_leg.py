"""tools/ship_vl_leg.py: what it reads from a leg's log and its recorded command before shipping."""
import pytest

from _tools import load_tool

ship = load_tool("ship_vl_leg")


def test_the_done_line_gives_the_wall_time_and_the_losses(tmp_path):
    # the form tools/vl_continue_run.py prints; a progress bar's carriage returns come before it
    log = tmp_path / "leg.log"
    log.write_text("step 10/2400 loss 3.1\rstep 2400/2400 loss 2.8\n"
                   "done 2018.7 2.781 locator (last 100) 2.324 track (last 100) 0.0\n")
    assert ship.read_done_line(log) == {"wall": 2018.7, "loss": 2.781, "locator": 2.324}
    (tmp_path / "unfinished.log").write_text("step 10/2400 loss 3.1\n")
    with pytest.raises(ValueError, match="no 'done' line"):
        ship.read_done_line(tmp_path / "unfinished.log")


def test_a_flag_is_read_from_the_recorded_command():
    command = ["tools/vl_continue_run.py", "--steps", "2400", "--init", "runs/vdm/x/checkpoint.pt"]
    assert ship._flag(command, "--steps") == "2400"
    assert ship._flag(command, "--init") == "runs/vdm/x/checkpoint.pt"
    assert ship._flag(command, "--data") is None
