"""Everything drawn: the reward figures, the attention figures, recorded episodes, the explorer, GIFs and frame
strips."""
