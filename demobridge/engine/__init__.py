"""Batch execution: jobs, load-once scene services, the in-process and Ray pools, the driver
and its one dataset writer. Ray is imported only by ``ray_pool`` and ``ray_worker``."""
