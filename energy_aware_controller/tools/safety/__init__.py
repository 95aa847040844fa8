"""Safety checks that need no ROS: the Monte Carlo of random goals and shoves."""
