"""The paper's section 3, reproduced through the ROS graph (``tvsmc reproduce``)."""
