"""Campaigns: many optimisation runs spread over several optimiser nodes, each run recorded.

``spec``: the runs a campaign file lists; ``table``: campaign.csv and the Markdown summary;
``bag_check``: whether a run's bag holds everything the run published; ``dispatch``: sending
the runs to the optimiser nodes through their ``~/optimize`` action; ``cli``: the
``balancing-campaign`` command. Only ``dispatch`` and ``cli`` import ROS.
"""
