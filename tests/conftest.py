"""Shared pytest fixtures: every DDS participant stays on localhost in its own domain."""
import os

import pytest

# Set before any test imports rclpy: localhost-only discovery, a domain per test session.
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', str(100 + os.getpid() % 100))


@pytest.fixture
def ros_domain(monkeypatch):
    """Give a test its own ROS_DOMAIN_ID (0-232 range) with localhost-only discovery."""
    domain = str(1 + (os.getpid() + id(monkeypatch)) % 200)
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    monkeypatch.setenv('ROS_DOMAIN_ID', domain)
    return int(domain)
