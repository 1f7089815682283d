<?xml version="1.0" encoding="UTF-8"?>
<!-- Station line_amr (see line_amr.toml): dock, say ready, wait for the part, take it to the start. -->
<root BTCPP_format="4" main_tree_to_execute="Main">
  <BehaviorTree ID="Main">
    <KeepRunningUntilFailure>
      <Sequence name="one trip">
        <MoveTo name="to the UR5's dock" pose="dock"/>
        <WaitForDigitalInput name="the UR5's last 'placed' is over" signal="in0" level="false"/>
        <SetDigitalOutput name="ready" signal="out0" value="true"/>
        <!-- "placed" from the UR5, or the deck's own sensor: a UR5 stopped between putting the part
             down and saying so must not keep the part waiting here (nor get a second one on top). -->
        <Parallel name="a part on the deck" success_count="1" failure_count="2">
          <WaitForDigitalInput name="part placed" signal="in0"/>
          <WaitForDigitalInput name="deck sensor" signal="in1"/>
        </Parallel>
        <SetDigitalOutput name="not ready any more" signal="out0" value="false"/>
        <!-- The part on the deck is this station's: its record (in a line of cells, with the part id
             and the record of the cell it came from). -->
        <TakeHandedPart name="take the part over" location="deck" part_type="part" part_id="{part_id}"/>
        <MoveTo name="to the start of the line" pose="line_start"/>
        <Sleep name="unload" msec="{unload_ms}"/>
        <FinishPart name="delivered" part_id="{part_id}" verdict="accept" reasons="" destination="line_start"/>
      </Sequence>
    </KeepRunningUntilFailure>
  </BehaviorTree>
</root>
