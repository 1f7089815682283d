<?xml version="1.0" encoding="UTF-8"?>
<!-- The handoff tests' upstream station (see hand_feed.toml). -->
<root BTCPP_format="4" main_tree_to_execute="Main">
  <BehaviorTree ID="Main">
    <KeepRunningUntilFailure>
      <Sequence>
        <TakeHandedPart name="a new part" part_type="block" location="in" part_id="{part_id}"/>
        <Sleep name="work on it" msec="{work_ms}"/>
        <!-- Handed over first (it waits there while the buffer is full), then its record finished:
             a kill while it waits leaves it interrupted here, not lost between the cells. -->
        <HandOver name="to the next cell" part_id="{part_id}"/>
        <FinishPart name="done here" part_id="{part_id}" verdict="accept" reasons="" destination="exit"/>
      </Sequence>
    </KeepRunningUntilFailure>
  </BehaviorTree>
</root>
