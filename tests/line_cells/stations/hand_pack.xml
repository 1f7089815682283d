<?xml version="1.0" encoding="UTF-8"?>
<!-- The handoff tests' downstream station (see hand_pack.toml). -->
<root BTCPP_format="4" main_tree_to_execute="Main">
  <BehaviorTree ID="Main">
    <KeepRunningUntilFailure>
      <Sequence>
        <TakeHandedPart name="wait for a part" location="entry" part_id="{part_id}"/>
        <Sleep name="work on it" msec="{work_ms}"/>
        <FinishPart name="done" part_id="{part_id}" verdict="accept" reasons="" destination="out"/>
      </Sequence>
    </KeepRunningUntilFailure>
  </BehaviorTree>
</root>
