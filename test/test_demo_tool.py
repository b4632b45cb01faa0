"""The demo client's pure parts: the error table rows and the trajectory plot."""

import math
import os

from nav_msgs.msg import Odometry
from navkf_ros.tools.demo import error_row, plot, yaw_of


def test_error_row_reports_centimetres_and_wrapped_degrees():
    """3-4-5 cm off and headings across the +/-pi seam give 5.00 cm and 2.00 deg."""
    row = error_row('ekf', (0.03, 0.04, math.radians(179.0)), (0.0, 0.0, math.radians(-179.0)))
    assert row == '| ekf | 5.00 | 2.00 |'


def test_yaw_of_reads_the_quaternion():
    """A yaw-only quaternion gives its angle back."""
    msg = Odometry()
    msg.pose.pose.orientation.z = math.sin(0.5 * 0.7)
    msg.pose.pose.orientation.w = math.cos(0.5 * 0.7)
    assert abs(yaw_of(msg) - 0.7) < 1e-12


def test_plot_writes_a_png_with_every_non_empty_track(tmp_path):
    """The plot is a PNG file; empty tracks are skipped without error."""
    path = os.path.join(str(tmp_path), 'demo.png')
    plot({'truth': [(0, 0, 0), (1, 1, 0.7)], 'odom (ekf_node)': [(0, 0, 0), (1, 1.01, 0.7)],
          'encoder': []}, (1.0, 1.0, 0.7), path)
    with open(path, 'rb') as fh:
        assert fh.read(8) == b'\x89PNG\r\n\x1a\n'
