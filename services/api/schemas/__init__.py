"""Request and response models: Base/Create/Update/Public families per resource, and the
`{data, count}` page every list endpoint returns."""
