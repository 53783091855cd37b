//! balancebot message types (wire layouts); see issue "The node set over DDS".
