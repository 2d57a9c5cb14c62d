#!/usr/bin/python3
"""ROS's own Python PointCloud2 code as the peer of ros/cloud_msg.cpp in test_ros_cloud_msg.

  pc2_tool.py write BAG   writes /points: one cloud made with sensor_msgs.point_cloud2.create_cloud
                          (x y z intensity float32, ring uint16, a padding gap, a NaN point)
  pc2_tool.py read BAG TOPIC
                          prints each message's fields and points (read_points) as JSON
"""
import json
import math
import sys

import rosbag
import rospy
from sensor_msgs import point_cloud2
from sensor_msgs.msg import PointField
from std_msgs.msg import Header


def write(path):
    fields = [PointField('x', 0, PointField.FLOAT32, 1),
              PointField('y', 4, PointField.FLOAT32, 1),
              PointField('z', 8, PointField.FLOAT32, 1),
              PointField('intensity', 16, PointField.FLOAT32, 1),  # 4 bytes of padding before
              PointField('ring', 20, PointField.UINT16, 1)]
    points = [(1.5, 0.0, 3.0, 0.0, 7), (math.nan, 0.5, 3.0, 10.0, 8), (-2.25, 1.0, 3.0, 20.0, 9)]
    header = Header(frame_id='velodyne', stamp=rospy.Time(12, 500000000))
    with rosbag.Bag(path, 'w') as bag:
        bag.write('/points', point_cloud2.create_cloud(header, fields, points), header.stamp)


def read(path, topic):
    with rosbag.Bag(path) as bag:
        for _, msg, _ in bag.read_messages(topics=[topic]):
            names = [f.name for f in msg.fields]
            points = [[None if isinstance(v, float) and math.isnan(v) else v for v in p]
                      for p in point_cloud2.read_points(msg)]
            print(json.dumps({'fields': names, 'types': [f.datatype for f in msg.fields],
                              'width': msg.width, 'height': msg.height, 'points': points}))


if __name__ == '__main__':
    if sys.argv[1] == 'write':
        write(sys.argv[2])
    else:
        read(sys.argv[2], sys.argv[3])
