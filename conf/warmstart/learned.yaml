# A trained policy: warmstart.checkpoint=PATH/policy.pt or pretrained:<name>
methods: [learned]
checkpoint: ???
